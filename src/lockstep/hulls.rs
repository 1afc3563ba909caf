//! Truth hulls unlike the model: issue 11's still-water hulls (`tests/scenario_wind.rs`,
//! `examples/wind_sweep.rs`) and issue 12's guided-run hulls (`tests/scenario_identify.rs`,
//! `examples/identify_sweep.rs`).

use holdfast_core::model::vessel::VesselParams;

/// The index in [`identify_hulls`] of the heavy hull, the one that slides and turns least.
pub const HEAVY: usize = 1;

/// Issue 12's guided-run hulls (name, truth hull): damping and thrust gains between 0.5x and
/// 2x the paper's, one with the couplings `a23`, `a32`.
pub fn identify_hulls() -> [(&'static str, VesselParams); 4] {
    let scaled = VesselParams::paper_scaled;
    [
        (
            "light damping, strong thrust",
            scaled([0.5, 0.6, 0.7, 1.5, 1.4, 1.3]),
        ),
        (
            "heavy damping, weak thrust",
            scaled([2.0, 1.8, 1.5, 0.6, 0.5, 0.7]),
        ),
        (
            "coupled sway and yaw",
            VesselParams {
                a23: 0.05,
                a32: -0.04,
                ..scaled([1.0, 1.3, 1.0, 1.0, 1.0, 1.5])
            },
        ),
        ("mixed", scaled([1.4, 0.5, 2.0, 0.8, 2.0, 0.5])),
    ]
}

/// (name, `VesselParams::paper_scaled` factors): half or twice the model's damping, 0.7 or
/// 1.4 times its thrust gains.
pub const MODEL_ERRORS: [(&str, [f64; 6]); 4] = [
    ("damping 0.5x", [0.5, 0.5, 0.5, 1.0, 1.0, 1.0]),
    ("damping 2x", [2.0, 2.0, 2.0, 1.0, 1.0, 1.0]),
    ("thrust 0.7x", [1.0, 1.0, 1.0, 0.7, 0.7, 0.7]),
    ("thrust 1.4x", [1.0, 1.0, 1.0, 1.4, 1.4, 1.4]),
];
