//! holdfast-sitl
