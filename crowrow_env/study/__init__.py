"""The study on top of the task: metrics, the evaluation harness, the paper's study
(Table I, Figs. 6-8), sweeps and the ``crowrow`` command line."""
