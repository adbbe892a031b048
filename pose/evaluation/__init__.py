"""fanfive.pose.evaluation — accuracy harnesses on rendered recordings with exact truth.

``markers``: marker 3D error by distance and size against bare OpenCV refinements
(``fanfive markers-accuracy``). ``filter``: raw vs filtered point error per point and distance
on rendered sessions (``fanfive filter-accuracy``).
"""
