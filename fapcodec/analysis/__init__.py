"""Analysis (section 4): estimate head pose and FAPs of every frame by analysis-by-synthesis.

pyramid -> render at the current estimate -> per-pixel linear system (eqs. 4-9) -> robust,
damped least squares -> move the model -> render again; coarse to fine.
"""
