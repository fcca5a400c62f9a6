"""What the paper's experiments measure: metrics, the analytic oracle, figures, reports.

Everything here works on a run's structured result array (columns ``time`` and
``component.variable``) so tests call the same code the reports use.
"""
