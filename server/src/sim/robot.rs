//! A simulated robot microcontroller on a pseudo-terminal, speaking the serial protocol.
