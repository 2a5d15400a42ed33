//! [`settings!`](crate::settings): a settings table whose every field carries its default
//! beside it, as burn's `#[derive(Config)]` with `#[config(default = …)]` does — one place per
//! table for a number, its doc line and its default.

/// A settings table: a serde struct that refuses unknown keys and fills absent ones with their
/// defaults, each field written `name: Type = default`, and its `Default`.
///
/// ```text
/// eamarl::settings! {
///     /// MATD3's settings (`[algo.matd3]`).
///     pub struct Matd3Config {
///         /// Critic updates per actor update (and per soft target update).
///         pub policy_delay: usize = 2,
///     }
/// }
/// ```
#[macro_export]
macro_rules! settings {
    ($(#[$meta:meta])* pub struct $name:ident {
        $($(#[$fmeta:meta])* pub $field:ident: $ty:ty = $default:expr,)*
    }) => {
        $(#[$meta])*
        #[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
        #[serde(deny_unknown_fields, default)]
        pub struct $name {
            $($(#[$fmeta])* pub $field: $ty,)*
        }

        impl Default for $name {
            fn default() -> Self {
                Self {
                    $($field: $default,)*
                }
            }
        }
    };
}
