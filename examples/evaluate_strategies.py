"""Evaluate the toy train's strategies over many random scenes: ``python -m drake_belief.evaluation``, as a script.

The harness lives in the package (:mod:`drake_belief.evaluation`); this file
only runs its command line, with the same flags (``--help`` lists them).

Example:
    python examples/evaluate_strategies.py --scenes 200 --strategies board,sweep,auto,none --workers 2 --out eval
    python examples/evaluate_strategies.py --scenes 200 --out eval --resume      # finish an interrupted run
"""

from drake_belief.evaluation import main

if __name__ == "__main__":
    main()
