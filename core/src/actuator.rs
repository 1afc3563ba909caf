//! Thruster mapping between the paper's command `tau` and an azimuthing thruster
//! (thrust `T`, azimuth `delta`: `tau_x = T cos delta`, `tau_y = T sin delta`) and between
//! those and RC PWM. Shared by the companion (which inverts it) and the SITL (which applies it).
