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

/// The largest magnitude of an exponent in a unit, written or resulting (`m^12`): physical
/// units stay far below it, and the exponents are stored in an `i8`.
pub const MAX_EXPONENT: i8 = 12;

/// Why a unit did not parse.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum UnitError {
    /// An atom the table does not know.
    Unknown(String),
    /// An exponent that is not an integer of magnitude at most [`MAX_EXPONENT`].
    Exponent(String),
}

impl fmt::Display for UnitError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            UnitError::Unknown(u) => write!(f, "unknown unit `{u}`"),
            UnitError::Exponent(u) => write!(
                f,
                "the exponents of `{u}` are out of range: whole numbers of magnitude at most \
                 {MAX_EXPONENT}"
            ),
        }
    }
}

/// Parses a unit as the grammar accepts it: atoms joined by `.` or `/`, each with an optional
/// integer power.
pub fn unit(text: &str) -> Result<Unit, UnitError> {
    let mut result = Unit {
        scale: 1.0,
        dim: Dim::NONE,
        angle: false,
    };
    let mut sign = 1i8;
    let mut rest = text;
    let mut first = true;
    let out_of_range = || UnitError::Exponent(text.to_string());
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
            Some((n, p)) => (n, p.parse::<i64>().map_err(|_| out_of_range())?),
            None => (factor, 1),
        };
        let a = atom(name).ok_or_else(|| UnitError::Unknown(name.to_string()))?;
        let power = i8::try_from(power)
            .ok()
            .filter(|p| (-MAX_EXPONENT..=MAX_EXPONENT).contains(p))
            .ok_or_else(out_of_range)?;
        let e = sign * power;
        let mut dim = result.dim;
        for (d, x) in dim.0.iter_mut().zip(a.dim.0) {
            *d = d
                .checked_add(x * e)
                .filter(|v| (-MAX_EXPONENT..=MAX_EXPONENT).contains(v))
                .ok_or_else(out_of_range)?;
        }
        result.scale *= a.scale.powi(i32::from(e));
        result.dim = dim;
        result.angle |= a.angle && e == 1 && text == name;
    }
    Ok(result)
}

/// [`unit`], without the reason it failed.
pub fn parse_unit(text: &str) -> Option<Unit> {
    unit(text).ok()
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

    #[test]
    fn exponents_out_of_range_are_refused_not_wrapped() {
        // m^1000 does not fit an i8; V^100 and m^12.m^12 overflow the exponents they build.
        for text in ["m^1000", "V^100", "m^12.m^12", "m^13", "s^-128"] {
            assert_eq!(unit(text), Err(UnitError::Exponent(text.into())), "{text}");
        }
        assert_eq!(unit("m^12").unwrap().dim, Dim([12, 0, 0, 0]));
        assert_eq!(unit("m/furlong"), Err(UnitError::Unknown("furlong".into())));
        // Left to right: m/s.kg is (m/s)·kg, m/s/kg is m/(s·kg) (docs/language.md).
        assert_eq!(unit("m/s.kg").unwrap().dim, Dim([1, 1, -1, 0]));
        assert_eq!(unit("m/s/kg").unwrap().dim, Dim([1, -1, -1, 0]));
    }
}
