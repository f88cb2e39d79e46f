//! Robot control (pure): unicycle errors, regulation law, waypoint sequencer, consensus formation law, wheel mapping and saturation.
