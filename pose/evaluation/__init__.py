"""fanfive.pose.evaluation — accuracy harnesses on data with exact truth.

``markers``: marker 3D error by distance and size against bare OpenCV refinements
(``fanfive markers-accuracy``). ``filter``: raw vs filtered point error per point and distance
on rendered sessions (``fanfive filter-accuracy``). ``body``: body joints through ``fanfive
solve``'s own path on bodies and motions made from real motion capture (``body_motion``; the
clip fetched by ``mocap_data``) (``fanfive body-accuracy``).
"""
