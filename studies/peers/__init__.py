"""Checks against the authors' own code and figures, and the page that gathers them.

``pem`` (LibC3P's C++ PEM solver), ``prob3`` (Ma 2018's MATLAB under Octave), ``sui_paper``
(Sui & Ding 2023's UR10 simulation and plotted figures), ``page`` (writes ``studies/PEERS.md``).
Each runs as ``python -m studies.peers.NAME``.
"""
