//! Recorded run signals (t and per robot x, y, θ, v, ω, e_x, e_y, e_θ, ω_l, ω_r) and CSV.
