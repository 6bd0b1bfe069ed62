"""Data bundled with the toolkit, installed as ``rollers.data``.

``reference/``: the model's reference curves (paper Figs. 3-5, reduced units), written by
the sweep code from ``configs/*.toml``; ``demo/``: a small synthetic experiment (three
movies, their post pictures, the experiment TOML and the truth it was rendered from);
``demo_tracks.parquet``: a small trajectory table for ``rollers analyze``. Found through
:func:`rollers.core.data_path`, so an installed wheel finds them as a checkout does.
"""
