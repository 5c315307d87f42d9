"""``nmsctl import-osim`` and ``nmsctl import-ceinms-rt``: build nmsctl models from existing ones."""
from __future__ import annotations

import math
import os
from pathlib import Path

import click

from nmsctl.cli.common import SEED, FiniteFloat, error_boundary, info
from nmsctl.errors import InputError, Issue, NmsctlError


def _names(value: str | None) -> list[str] | None:
    if value is None:
        return None
    out = [v.strip() for v in value.replace(" ", ",").split(",") if v.strip()]
    return out or None


def _ranges(values) -> dict[str, tuple[float, float]]:
    """``NAME=LO:HI`` (degrees) -> radians."""
    out = {}
    for item in values:
        name, sep, span = item.partition("=")
        lo, sep2, hi = span.partition(":")
        try:
            if not (sep and sep2):
                raise ValueError
            out[name.strip()] = (math.radians(float(lo)), math.radians(float(hi)))
        except ValueError:
            raise NmsctlError(f"--range '{item}': expected NAME=MIN:MAX in degrees, e.g. "
                              "knee_angle_r=-120:10") from None
    return out


def _command(ctx) -> str:
    """The invocation as an equivalent, shell-quoted ``nmsctl <command> ...`` line (from the parsed
    parameters, so it is the same however the command was started).
    """
    import shlex

    parts = ["nmsctl", ctx.info_name]
    for p in ctx.command.params:
        value = ctx.params.get(p.name)
        if isinstance(p, click.Argument):
            parts.append(str(value))
            continue
        if value is None or value == p.default or value == () or value is False:
            continue
        flag = max(p.opts, key=len)
        if p.is_flag:
            parts.append(flag)
        elif p.multiple:
            for v in value:
                parts += [flag, str(v)]
        else:
            parts += [flag, f"{value:g}" if isinstance(value, float) else str(value)]
    return " ".join(shlex.quote(x) for x in parts)


def _write(ctx, result, output, extra_provenance):
    from nmsctl.io.commit import check_not_inputs
    from nmsctl.provenance import provenance
    from nmsctl.setup.model_xml import read_model, write_model

    extra_provenance["import_command"] = _command(ctx)
    inputs = extra_provenance.pop("_inputs", [])
    check_not_inputs([(output, "-o")], inputs, what="the model to write")
    out = Path(output).absolute()
    if out.parent.exists() and not out.parent.is_dir():
        raise InputError([Issue(None, None, "-o", f"{out.parent} is a file, not a folder; choose another path")])
    problems = []
    if out.suffix.lower() != ".xml":
        problems.append(f"{output} must end with .xml (it is a model file)")
    if out.is_dir():
        problems.append(f"{output} is a directory; name the model file to write")
    elif out.exists() and not _written_by_nmsctl(out):
        problems.append(f"{output} exists and was not written by nmsctl; nmsctl never replaces other files: "
                        "choose another path (or delete it yourself)")
    if problems:
        raise InputError([Issue(None, None, "-o", m) for m in problems])
    out.parent.mkdir(parents=True, exist_ok=True)
    prov = provenance(None, inputs, extra_provenance)
    # what we write must read back (schema and range checks) before it replaces anything
    check = out.with_name(f".{out.name}.nmsctl-check-{os.getpid()}.xml")
    try:
        write_model(result.model, check, provenance=prov)
        read_model(check)
        os.replace(check, out)
    finally:
        check.unlink(missing_ok=True)


def _written_by_nmsctl(path: Path) -> bool:
    """True for a model file nmsctl wrote (its first lines say so)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096)
    except OSError:
        return False
    return b"<!-- written by nmsctl " in head


@click.command("import-osim")
@click.argument("osim", type=click.Path(dir_okay=False))
@click.option("--dofs", required=True, help="Coordinates to model, comma-separated (e.g. knee_angle_r,ankle_angle_r).")
@click.option("--muscles", default=None, help="Muscles to import, comma-separated (default: all spanning the DOFs).")
@click.option("--extra-coordinates", default=None,
              help="Coordinates that also vary in the B-splines (for muscles that span them) without being "
                   "modelled DOFs, e.g. hip_flexion_r for the hamstrings of a knee model.")
@click.option("--range", "ranges", multiple=True, metavar="NAME=MIN:MAX",
              help="Grid range of a coordinate in degrees (default: its range in the .osim). Repeatable.")
@click.option("--node-spacing", type=FiniteFloat(), default=5.0, show_default=True,
              help="Largest B-spline node spacing, degrees.")
@click.option("--samples-per-interval", type=click.IntRange(1, 10), default=2, show_default=True,
              help="OpenSim length samples per node interval along each coordinate.")
@click.option("--validation-poses", type=click.IntRange(0, 100000), default=200, show_default=True,
              help="Random poses per spline group at which the fit is checked against OpenSim.")
@click.option("--seed", type=SEED, default=0, show_default=True, help="Seed of the validation poses.")
@click.option("--curve-set", type=click.Choice(["auto", "ceinms", "deGrooteFregly2016", "thelen2003", "millard2012"]),
              default="auto", show_default=True, help="Muscle curves; auto: from the muscles' OpenSim class.")
@click.option("--c1", type=FiniteFloat(), default=None, help="Activation c1 of every MTU (default -0.9).")
@click.option("--c2", type=FiniteFloat(), default=None, help="Activation c2 of every MTU (default -0.85).")
@click.option("--shape-factor", type=FiniteFloat(), default=None, help="Activation shape factor A (default -1.5).")
@click.option("--em-delay", type=FiniteFloat(), default=None, help="Electromechanical delay, s (default 0.015).")
@click.option("--no-kinematics", is_flag=True,
              help="Parameters only: no B-splines, no OpenSim needed (use MuscleAnalysis lengths/moment arms).")
@click.option("--name", default=None, help="Model name (default: the OpenSim model's).")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="Model XML to write.")
@click.pass_context
@error_boundary
def import_osim(ctx, osim, dofs, muscles, extra_coordinates, ranges, node_spacing, samples_per_interval,
                validation_poses, seed, curve_set, c1, c2, shape_factor, em_delay, no_kinematics, name, output):
    """Import the OpenSim model OSIM as an nmsctl model XML with B-spline MTU kinematics.

    Muscle parameters are read from the .osim file; MTU lengths are sampled with OpenSim
    (pip install "nmsctl[opensim]") and fitted with cubic B-splines, then checked against OpenSim
    at random poses. The fit errors are written into the model and printed.
    """
    from nmsctl.importers import import_osim as run_import

    if not node_spacing > 0:
        raise NmsctlError(f"--node-spacing {node_spacing:g}: must be > 0 degrees")
    activation = {k: v for k, v in (("c1", c1), ("c2", c2), ("shape_factor", shape_factor),
                                    ("em_delay", em_delay)) if v is not None}
    dof_list = _names(dofs) or []
    result = run_import(osim, dof_list, muscles=_names(muscles), ranges=_ranges(ranges),
                        extra_coordinates=_names(extra_coordinates), node_spacing=math.radians(node_spacing),
                        samples_per_interval=samples_per_interval, validation_poses=validation_poses, seed=seed,
                        curve_set=curve_set, activation=activation, kinematics=not no_kinematics, name=name)
    _write(ctx, result, output, {"_inputs": result.inputs})
    if result.fits and not no_kinematics:
        info(ctx, result.table())
    for w in result.warnings:
        info(ctx, f"warning: {w}")
    m = result.model
    curves = f"curve set {m.curve_set}" if not m.curves else "point curves " + (
        "(Millard2012, sampled from OpenSim)" if "curves" in m.provenance else f"over {m.curve_set}")
    info(ctx, f"wrote {output}: {len(m.mtus)} MTUs, DOFs {', '.join(m.dof_names)}, {curves}, "
              f"{len(m.spline_groups)} spline groups ({result.seconds.get('total', 0.0):.1f} s)")


@click.command("import-ceinms-rt")
@click.argument("subject", type=click.Path(dir_okay=False))
@click.option("--splines", required=True, type=click.Path(),
              help="Folder of CEINMS-RT spline coefficient files (or one file).")
@click.option("--activation", type=click.Choice(["exponential", "piecewise"]), default="exponential",
              show_default=True, help="Activation model the model is meant for (checks the shape factors).")
@click.option("--em-delay", type=FiniteFloat(), default=None,
              help="Electromechanical delay for every MTU, s (CEINMS-RT keeps it in its setups as <EMD>).")
@click.option("--all-mtus", is_flag=True, help="Keep MTUs that span none of the subject's DOFs.")
@click.option("--name", default=None, help="Model name (default: the subject file's stem).")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="Model XML to write.")
@click.pass_context
@error_boundary
def import_ceinms_rt(ctx, subject, splines, activation, em_delay, all_mtus, name, output):
    """Import a CEINMS-RT SUBJECT XML and its B-spline coefficient files as an nmsctl model XML."""
    from nmsctl.importers import import_ceinms_rt as run_import

    result = run_import(subject, splines, activation=activation, em_delay=em_delay, all_mtus=all_mtus, name=name)
    _write(ctx, result, output, {"_inputs": result.inputs})
    for w in result.warnings:
        info(ctx, f"warning: {w}")
    m = result.model
    info(ctx, f"wrote {output}: {len(m.mtus)} MTUs, DOFs {', '.join(m.dof_names)}, "
              f"{len(m.spline_groups)} spline groups")
