//! Safety: the per-tick collision guard and the barrier-certificate velocity filter.
