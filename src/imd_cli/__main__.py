"""`python -m imd_cli` (what torchrun launches for DDP training)."""

from imd_cli.app import main

main()
