//! The thesis's experiments reproduced in simulation (`convoy experiment`).
