//! The `--grid NAME=MIN:MAX:N` and `--slices-deg` options of `holdfast maps`.

use holdfast_core::maps::manifold::ManifoldGrid;
use holdfast_core::maps::roc::RocGrid;
use holdfast_core::maps::Axis;

/// The axes `--grid` can set: the region-of-convergence grid and the manifold's `(X, Y)`.
pub const AXES: [&str; 8] = ["v", "z2", "u", "r", "z1", "psi", "x", "y"];

/// One `--grid` option.
#[derive(Debug, Clone, PartialEq)]
pub struct GridArg {
    pub name: String,
    pub axis: Axis,
}

/// Parse `NAME=MIN:MAX:N` (or `NAME=VALUE` for a single point); the axis is validated.
pub fn parse_grid(s: &str) -> Result<GridArg, String> {
    let (name, spec) = s
        .split_once('=')
        .ok_or_else(|| format!("`{s}`: expected NAME=MIN:MAX:N, e.g. v=-3:3:41"))?;
    let name = name.trim();
    if !AXES.contains(&name) {
        return Err(format!(
            "`{s}`: unknown axis `{name}` (one of {})",
            AXES.join(", ")
        ));
    }
    let num = |p: &str| {
        p.trim()
            .parse::<f64>()
            .map_err(|e| format!("`{s}`: `{p}` is not a number ({e})"))
    };
    let parts: Vec<&str> = spec.split(':').collect();
    let axis = match parts.as_slice() {
        [v] => Axis::point(num(v)?),
        [a, b, n] => Axis::new(
            num(a)?,
            num(b)?,
            n.trim()
                .parse::<usize>()
                .map_err(|e| format!("`{s}`: N = `{n}` is not a count of points ({e})"))?,
        ),
        _ => return Err(format!("`{s}`: expected NAME=MIN:MAX:N or NAME=VALUE")),
    };
    axis.validate(name).map_err(|e| format!("`{s}`: {e}"))?;
    Ok(GridArg {
        name: name.to_string(),
        axis,
    })
}

/// The headings of `--slices-deg`, in radians.
#[derive(Debug, Clone, PartialEq)]
pub struct Slices(pub Vec<f64>);

/// Parse `--slices-deg A,B,...` (headings in degrees) to radians.
pub fn parse_slices(s: &str) -> Result<Slices, String> {
    let v = s
        .split(',')
        .map(|p| {
            p.trim()
                .parse::<f64>()
                .ok()
                .filter(|d| d.is_finite())
                .map(f64::to_radians)
                .ok_or_else(|| format!("`{p}` is not a heading in degrees"))
        })
        .collect::<Result<Vec<_>, _>>()?;
    if v.is_empty() || v.len() > 64 {
        return Err(format!("`{s}`: give 1 to 64 headings"));
    }
    Ok(Slices(v))
}

/// Apply the `--grid` options to the default grids.
pub fn apply(args: &[GridArg], roc: &mut RocGrid, manifold: &mut ManifoldGrid) {
    for g in args {
        let slot = match g.name.as_str() {
            "v" => &mut roc.v,
            "z2" => &mut roc.z2,
            "u" => &mut roc.u,
            "r" => &mut roc.r,
            "z1" => &mut roc.z1,
            "psi" => &mut roc.psi,
            "x" => &mut manifold.x,
            _ => &mut manifold.y,
        };
        *slot = g.axis;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn good_grids_parse() {
        assert_eq!(
            parse_grid("v=-3:3:41").unwrap().axis,
            Axis::new(-3.0, 3.0, 41)
        );
        assert_eq!(parse_grid("psi=0").unwrap().axis, Axis::point(0.0));
        assert_eq!(
            parse_slices("0, 90,-90").unwrap().0,
            vec![0.0, 90f64.to_radians(), -90f64.to_radians()]
        );
    }

    #[test]
    fn bad_grids_say_what_is_wrong() {
        for (s, want) in [
            ("v", "expected NAME=MIN:MAX:N"),
            ("w=0:1:3", "unknown axis `w`"),
            ("v=a:1:3", "`a` is not a number"),
            ("v=0:1:x", "not a count"),
            ("v=0:1:0", "v.n"),
            ("v=1:0:5", "v.max"),
            ("v=1:1:5", "need max > min"),
            ("v=0:1", "expected NAME=MIN:MAX:N or NAME=VALUE"),
            ("z2=0:nan:3", "z2.max"),
            ("x=0:1:1000000", "1 to 100000 points"),
        ] {
            let e = parse_grid(s).unwrap_err();
            assert!(e.contains(want), "`{s}`: {e}");
        }
        assert!(parse_slices("0,x").unwrap_err().contains("`x`"));
    }
}
