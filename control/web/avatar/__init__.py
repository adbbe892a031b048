"""fanfive.control.web.avatar: the user's own avatar as the participants' copy (``--avatar``).

Takes a VRM 0.x, VRM 1.0 or humanoid glTF/GLB file (:mod:`.gltf` reads it, :mod:`.model` finds
its humanoid bones and its mesh at rest) and copies' joints; gives, per copy, the avatar's bone
poses (:mod:`.retarget`) for a viser skinned mesh in each participant's scene (:mod:`.skinned`).
"""
