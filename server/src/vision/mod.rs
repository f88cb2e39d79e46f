//! Overhead camera tracking: camera models, ArUco detection (the only OpenCV code), frame sources and overlay.
