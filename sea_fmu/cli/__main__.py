"""``python -m sea_fmu.cli``: the sea-fmu command line."""

from sea_fmu.cli.app import main

main()
