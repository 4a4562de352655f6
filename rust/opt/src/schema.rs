//! What a configuration type says about its own schema.
//!
//! A script host reads tables into the configurations of this crate by
//! serde. To suggest a name for a misspelt key it needs the names the type
//! accepts; [`field_names`] asks the type's own `Deserialize` for them (the
//! list serde derives, aliases included), so no second list can drift from
//! the fields.

use serde::de::{self, Deserialize, Visitor};
use std::fmt;

/// The keys a struct's deserializer accepts: every field's name and its
/// aliases, in declaration order. Empty for a type that is not a struct
/// (an enum, a number, …).
pub fn field_names<T: for<'de> Deserialize<'de>>() -> &'static [&'static str] {
    match T::deserialize(Probe) {
        Err(Found(Some(fields))) => fields,
        _ => &[],
    }
}

/// A deserializer that only records the field list it is asked for.
struct Probe;

/// The outcome of a probe, carried as the "error" that stops deserializing.
#[derive(Debug)]
struct Found(Option<&'static [&'static str]>);

impl fmt::Display for Found {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("schema probe")
    }
}

impl std::error::Error for Found {}

impl de::Error for Found {
    fn custom<T: fmt::Display>(_: T) -> Self {
        Found(None)
    }
}

impl<'de> de::Deserializer<'de> for Probe {
    type Error = Found;

    fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, Found> {
        Err(Found(None))
    }

    fn deserialize_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        fields: &'static [&'static str],
        _: V,
    ) -> Result<V::Value, Found> {
        Err(Found(Some(fields)))
    }

    serde::forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string
        bytes byte_buf option unit unit_struct newtype_struct seq tuple
        tuple_struct map enum identifier ignored_any
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(serde::Deserialize)]
    #[allow(dead_code)]
    struct Two {
        a: u8,
        #[serde(alias = "bee")]
        b: u8,
        #[serde(skip)]
        c: u8,
    }

    #[test]
    fn names_are_the_fields_with_their_aliases() {
        assert_eq!(field_names::<Two>(), ["a", "b", "bee"]);
        assert!(field_names::<f64>().is_empty());
        assert!(field_names::<crate::Acquisition>().is_empty());
    }
}
