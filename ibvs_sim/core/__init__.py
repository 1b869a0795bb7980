"""Math core: frames, camera intrinsics and projection, the point-feature model, tag
geometry, PnP, the joint-limit weights of a redundant arm and the package's exceptions.
Imports numpy, scipy (and OpenCV for PnP), never another layer of the package."""
