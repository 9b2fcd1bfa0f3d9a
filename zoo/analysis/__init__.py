"""Analysis of a sweep's trials: pure functions on data frames (no MLflow, Ray or rendering).

    claims.py     the paper's claims as orderings, and a verdict per claim across seeds
    summary.py    mean, std and count over seeds per row, and the best row per metric
    chance.py     how far a row is from chance (the learned-row guard every claim passes first)
    mismatch.py   does reconstruction rank action quality? (paper Fig. 1), with an interval over presets
    power.py      the smallest effect a claim could detect, and Holm's correction across a file's claims
"""
