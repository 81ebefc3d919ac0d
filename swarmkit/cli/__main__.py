"""`python -m swarmkit.cli`."""

from . import main

main()
