//! Per-episode distributions of a scalar: a fixed value or a
//! `uniform`/`loguniform`/`choice` distribution (`docs/task.md`,
//! "Randomization").
//!
//! In TOML a fixed value is a number, a distribution a one-key inline table:
//! `payload_mass = { uniform = [1.0e4, 2.17e5] }`,
//! `rope = { loguniform = [5.0, 30.0] }`, `slew = { choice = [0.0, 1.57] }`.

use std::fmt;

use rand::{Rng, RngExt};
use serde::de::{self, MapAccess, SeqAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::error::{CraneError, Result};

/// A scalar drawn once per episode.
#[derive(Debug, Clone, PartialEq)]
pub enum Dist {
    /// Always this value.
    Fixed(f64),
    /// Uniform on `[low, high]`.
    Uniform {
        /// Lower bound.
        low: f64,
        /// Upper bound.
        high: f64,
    },
    /// `exp(U(ln low, ln high))`: uniform in the logarithm, for scale
    /// parameters such as masses and lengths.
    LogUniform {
        /// Lower bound, > 0.
        low: f64,
        /// Upper bound.
        high: f64,
    },
    /// One of the listed values with equal probability.
    Choice(Vec<f64>),
}

impl Dist {
    /// Draws one value.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> f64 {
        match self {
            Dist::Fixed(v) => *v,
            Dist::Uniform { low, high } => low + (high - low) * rng.random::<f64>(),
            Dist::LogUniform { low, high } => (low.ln() + (high.ln() - low.ln()) * rng.random::<f64>()).exp(),
            Dist::Choice(values) => values[rng.random_range(0..values.len())],
        }
    }

    /// Smallest and largest value the distribution can produce.
    pub fn support(&self) -> (f64, f64) {
        match self {
            Dist::Fixed(v) => (*v, *v),
            Dist::Uniform { low, high } | Dist::LogUniform { low, high } => (*low, *high),
            Dist::Choice(values) => values.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(*v), hi.max(*v))),
        }
    }

    /// Checks bounds and values; `field` names the distribution in errors.
    pub fn validate(&self, field: &str) -> Result<()> {
        let bounds = |low: f64, high: f64| -> Result<()> {
            if !(low.is_finite() && high.is_finite()) {
                return Err(CraneError::invalid(field, format!("[{low}, {high}]"), "finite bounds"));
            }
            if low > high {
                return Err(CraneError::invalid(field, format!("[{low}, {high}]"), "bounds [low, high] with low <= high"));
            }
            Ok(())
        };
        match self {
            Dist::Fixed(v) if !v.is_finite() => Err(CraneError::invalid(field, v, "a finite number")),
            Dist::Fixed(_) => Ok(()),
            Dist::Uniform { low, high } => bounds(*low, *high),
            Dist::LogUniform { low, high } => {
                bounds(*low, *high)?;
                if *low <= 0.0 {
                    return Err(CraneError::invalid(field, low, "a loguniform lower bound > 0"));
                }
                Ok(())
            }
            Dist::Choice(values) if values.is_empty() => Err(CraneError::invalid(field, "[]", "at least one choice")),
            Dist::Choice(values) => match values.iter().find(|v| !v.is_finite()) {
                Some(v) => Err(CraneError::invalid(field, v, "finite choices")),
                None => Ok(()),
            },
        }
    }
}

impl Serialize for Dist {
    fn serialize<S: Serializer>(&self, serializer: S) -> std::result::Result<S::Ok, S::Error> {
        match self {
            Dist::Fixed(v) => serializer.serialize_f64(*v),
            Dist::Uniform { low, high } => one_key(serializer, "uniform", &[*low, *high]),
            Dist::LogUniform { low, high } => one_key(serializer, "loguniform", &[*low, *high]),
            Dist::Choice(values) => one_key(serializer, "choice", values),
        }
    }
}

fn one_key<S: Serializer>(serializer: S, key: &str, values: &[f64]) -> std::result::Result<S::Ok, S::Error> {
    let mut map = serializer.serialize_map(Some(1))?;
    map.serialize_entry(key, values)?;
    map.end()
}

const EXPECTED: &str = "a number, or a table with one key: `uniform = [low, high]`, `loguniform = [low, high]` or `choice = [values...]`";

struct DistVisitor;

impl<'de> Visitor<'de> for DistVisitor {
    type Value = Dist;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(EXPECTED)
    }

    fn visit_f64<E: de::Error>(self, v: f64) -> std::result::Result<Dist, E> {
        Ok(Dist::Fixed(v))
    }

    fn visit_i64<E: de::Error>(self, v: i64) -> std::result::Result<Dist, E> {
        Ok(Dist::Fixed(v as f64))
    }

    fn visit_u64<E: de::Error>(self, v: u64) -> std::result::Result<Dist, E> {
        Ok(Dist::Fixed(v as f64))
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> std::result::Result<Dist, A::Error> {
        let Some(key) = map.next_key::<String>()? else {
            return Err(de::Error::invalid_length(0, &EXPECTED));
        };
        let values: Vec<f64> = map.next_value_seed(Numbers)?;
        if map.next_key::<String>()?.is_some() {
            return Err(de::Error::custom(format!("expected {EXPECTED}, got a table with more than one key")));
        }
        let pair = |kind: &str| -> std::result::Result<(f64, f64), A::Error> {
            match values.as_slice() {
                [low, high] => Ok((*low, *high)),
                other => Err(de::Error::custom(format!("`{kind}` takes [low, high], got {} values", other.len()))),
            }
        };
        match key.as_str() {
            "uniform" => pair("uniform").map(|(low, high)| Dist::Uniform { low, high }),
            "loguniform" => pair("loguniform").map(|(low, high)| Dist::LogUniform { low, high }),
            "choice" => Ok(Dist::Choice(values)),
            other => Err(de::Error::unknown_variant(other, &["uniform", "loguniform", "choice"])),
        }
    }
}

/// A list of numbers in which integers are accepted as floats.
struct Numbers;

impl<'de> de::DeserializeSeed<'de> for Numbers {
    type Value = Vec<f64>;

    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> std::result::Result<Vec<f64>, D::Error> {
        deserializer.deserialize_seq(self)
    }
}

impl<'de> Visitor<'de> for Numbers {
    type Value = Vec<f64>;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a list of numbers")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> std::result::Result<Vec<f64>, A::Error> {
        let mut out = Vec::new();
        while let Some(value) = seq.next_element::<Number>()? {
            out.push(value.0);
        }
        Ok(out)
    }
}

/// A number that may be written as a TOML integer or float.
struct Number(f64);

impl<'de> Deserialize<'de> for Number {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> std::result::Result<Self, D::Error> {
        struct V;
        impl Visitor<'_> for V {
            type Value = Number;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a number")
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> std::result::Result<Number, E> {
                Ok(Number(v))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> std::result::Result<Number, E> {
                Ok(Number(v as f64))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> std::result::Result<Number, E> {
                Ok(Number(v as f64))
            }
        }
        deserializer.deserialize_any(V)
    }
}

impl<'de> Deserialize<'de> for Dist {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> std::result::Result<Self, D::Error> {
        deserializer.deserialize_any(DistVisitor)
    }
}
