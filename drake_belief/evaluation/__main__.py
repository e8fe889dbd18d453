"""``python -m drake_belief.evaluation``: see :mod:`drake_belief.evaluation.command_line`."""

from drake_belief.evaluation.command_line import main

if __name__ == "__main__":
    main()
