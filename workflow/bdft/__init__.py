"""bdft: model-based biodynamic feedthrough (BDFT) cancellation for touchscreens.

One module per stage of the method of Khoshnewiszadeh (2020):
signals (Table 1, Eq. 2), io (raw-log contract), simulate (the experiment), frf (Eq. 3),
fit (Eq. 4-5), models (SA/OSFA, discrete realisation), cancel (Eq. 1, 6, 5.8), stats
(Table 4, H1-H3), figures, report.
"""

__version__ = "0.1.0"
