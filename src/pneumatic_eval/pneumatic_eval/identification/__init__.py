"""Identification of a real axis from its bags (docs/identification.md): the excitation's
coverage, the data of a bag per period, the equation-error and free-run fits, the fit
report and the params file the nodes take with ``--params-file``."""
