"""fanfive.control.outputs — results out: VR wire formats and files.

``osc_frames`` (OSC bundling into datagrams, rate caps), ``vmc`` (VMC protocol performer),
``vrchat_osc`` (VRChat OSC trackers), ``vmt`` (SteamVR virtual trackers), ``avatar_copies``
(every participant's copy as OSC), ``avatars_file`` (``avatars.csv`` and ``events.csv``).
Each converts from the world frame once, at the boundary.
"""
