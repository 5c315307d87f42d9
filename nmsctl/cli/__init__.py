"""The ``nmsctl`` command line: one thin click module per command."""
