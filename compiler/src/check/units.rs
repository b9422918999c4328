//! Units: parse a unit as written (`deg`, `kg.m^2`, `N.m.s/rad`) into a scale to SI and a
//! dimension, so that every number leaves `check` in SI.

use std::fmt;

/// Exponents of the SI base dimensions (m, kg, s, A). Angles are dimensionless.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Dim(pub [i8; 4]);

impl Dim {
    /// Dimensionless.
    pub const NONE: Dim = Dim([0; 4]);
    /// Time.
    pub const TIME: Dim = Dim([0, 0, 1, 0]);

    fn pow(self, e: i8) -> Dim {
        Dim(self.0.map(|x| x * e))
    }
    fn mul(self, o: Dim) -> Dim {
        Dim([
            self.0[0] + o.0[0],
            self.0[1] + o.0[1],
            self.0[2] + o.0[2],
            self.0[3] + o.0[3],
        ])
    }
}

impl fmt::Display for Dim {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if *self == Dim::NONE {
            return f.write_str("dimensionless");
        }
        let mut parts = Vec::new();
        for (name, e) in ["m", "kg", "s", "A"].iter().zip(self.0) {
            match e {
                0 => {}
                1 => parts.push(name.to_string()),
                e => parts.push(format!("{name}^{e}")),
            }
        }
        f.write_str(&parts.join("·"))
    }
}

/// A unit: multiply a value by `scale` to get SI.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Unit {
    /// Factor to SI.
    pub scale: f64,
    /// Dimension.
    pub dim: Dim,
    /// Whether the unit is an angle (rad, deg).
    pub angle: bool,
}

fn atom(name: &str) -> Option<Unit> {
    let u = |scale, d: [i8; 4]| Unit {
        scale,
        dim: Dim(d),
        angle: false,
    };
    Some(match name {
        "rad" => Unit {
            angle: true,
            ..u(1.0, [0; 4])
        },
        "deg" => Unit {
            angle: true,
            ..u(std::f64::consts::PI / 180.0, [0; 4])
        },
        "s" => u(1.0, [0, 0, 1, 0]),
        "ms" => u(1e-3, [0, 0, 1, 0]),
        "us" => u(1e-6, [0, 0, 1, 0]),
        "min" => u(60.0, [0, 0, 1, 0]),
        "Hz" => u(1.0, [0, 0, -1, 0]),
        "kg" => u(1.0, [0, 1, 0, 0]),
        "m" => u(1.0, [1, 0, 0, 0]),
        "cm" => u(1e-2, [1, 0, 0, 0]),
        "mm" => u(1e-3, [1, 0, 0, 0]),
        "N" => u(1.0, [1, 1, -2, 0]),
        "Nm" => u(1.0, [2, 1, -2, 0]),
        "A" => u(1.0, [0, 0, 0, 1]),
        "V" => u(1.0, [2, 1, -3, -1]),
        "W" => u(1.0, [2, 1, -3, 0]),
        "ohm" => u(1.0, [2, 1, -3, -2]),
        "H" => u(1.0, [2, 1, -2, -2]),
        "mH" => u(1e-3, [2, 1, -2, -2]),
        "Wb" => u(1.0, [2, 1, -2, -1]),
        "J" => u(1.0, [2, 1, -2, 0]),
        "mA" => u(1e-3, [0, 0, 0, 1]),
        "mV" => u(1e-3, [2, 1, -3, -1]),
        "kHz" => u(1e3, [0, 0, -1, 0]),
        _ => return None,
    })
}

/// Parses a unit as the grammar accepts it: atoms joined by `.` or `/`, each with an optional
/// integer power. Returns `None` for an atom the table does not know.
pub fn parse_unit(text: &str) -> Option<Unit> {
    let mut result = Unit {
        scale: 1.0,
        dim: Dim::NONE,
        angle: false,
    };
    let mut sign = 1i8;
    let mut rest = text;
    let mut first = true;
    while !rest.is_empty() {
        if !first {
            let (op, tail) = rest.split_at(1);
            sign = if op == "/" { -1 } else { 1 };
            rest = tail;
        }
        first = false;
        let end = rest.find(['.', '/']).unwrap_or(rest.len());
        let (factor, tail) = rest.split_at(end);
        rest = tail;
        let (name, power) = match factor.split_once('^') {
            Some((n, p)) => (n, p.parse::<i8>().ok()?),
            None => (factor, 1),
        };
        let a = atom(name)?;
        let e = sign * power;
        result.scale *= a.scale.powi(i32::from(e));
        result.dim = result.dim.mul(a.dim.pow(e));
        result.angle |= a.angle && e == 1 && text == name;
    }
    Some(result)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_table() {
        let deg = parse_unit("deg").unwrap();
        assert!((deg.scale - std::f64::consts::PI / 180.0).abs() < 1e-18);
        assert!(deg.angle);
        assert_eq!(parse_unit("ms").unwrap().dim, Dim::TIME);
        assert_eq!(parse_unit("kg.m^2").unwrap().dim, Dim([2, 1, 0, 0]));
        assert_eq!(parse_unit("N.m.s/rad").unwrap().dim, Dim([2, 1, -1, 0]));
        assert_eq!(parse_unit("m/s^2").unwrap().dim, Dim([1, 0, -2, 0]));
        assert!((parse_unit("mm/ms").unwrap().scale - 1.0).abs() < 1e-15);
        assert_eq!(parse_unit("V").unwrap().dim.to_string(), "m^2·kg·s^-3·A^-1");
    }
}
