"""``python -m ctr_casadi.bench``: run the benchmark."""

from . import main

main()
