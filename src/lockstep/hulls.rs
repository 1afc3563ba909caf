//! The truth hulls of issue 12's guided-run tests (`tests/scenario_identify.rs`) and of
//! `examples/identify_sweep.rs`: damping and thrust gains between 0.5x and 2x the paper's,
//! one with the couplings `a23`, `a32`.

use holdfast_core::model::vessel::VesselParams;

/// (name, truth hull).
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
