"""Print the shell commands of the README's "Set-up" section, one per line (CI runs them in order).

A command is the content of a fenced ```bash block inside the section that starts with a heading
"## Set-up" and ends at the next "## " heading; continuation lines (ending with a backslash) are joined.
"""
import sys

lines = open(sys.argv[1], encoding="utf-8").read().splitlines()
in_section = in_block = False
block: list[str] = []
for line in lines:
    if line.startswith("## "):
        in_section = line.lower().startswith("## set-up")
        continue
    if not in_section:
        continue
    if line.strip().startswith("```"):
        if in_block:
            print(" ".join(part.rstrip("\\").strip() for part in block if part.strip()))
            block = []
        in_block = not in_block and line.strip() == "```bash"
        continue
    if in_block:
        block.append(line)
