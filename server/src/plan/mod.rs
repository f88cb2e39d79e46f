//! Route planning: A*, reserved multi-route planning (Algorithm 2) and corner trimming (Algorithm 3).
