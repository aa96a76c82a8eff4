"""Evaluator for the pneumatic axis: MCAP recording, the index I(e,u), offline analysis and the paper comparison."""
