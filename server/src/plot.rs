//! PNG plots like the thesis figures (paths over the map, v and ω, errors, wheel speeds).
