//! The instruction sets the kernel is compiled for, declared once.
//!
//! [`instruction_sets!`](crate::instruction_sets) hands its callback the list
//! `Name => ["feature", …]`, fastest first. The same feature literals become
//! the `#[target_feature]` attributes of each compiled copy and the run-time
//! detection that allows it, so the two cannot drift apart.

/// Calls `$callback! { [args] Name => ["feature", …]; … }` with every
/// instruction set beyond the build target's baseline, fastest first
/// (x86-64 feature names), after the optional `args` given here. Use
/// [`with_features!`](crate::with_features) for the attributes and
/// [`detected!`](crate::detected) for the run-time check.
#[macro_export]
macro_rules! instruction_sets {
    ($callback:ident $(, $($args:tt)*)?) => {
        $callback! {
            [$($($args)*)?]
            Avx512 => ["avx512f", "avx512dq", "avx512vl", "avx2", "fma"];
            Avx2 => ["avx2", "fma"];
        }
    };
}

/// `fn` items compiled with the listed target features (x86-64 only).
#[macro_export]
macro_rules! with_features {
    ([$($feature:tt),*] $item:item) => {
        #[cfg(target_arch = "x86_64")]
        $(#[target_feature(enable = $feature)])*
        $item
    };
}

/// Whether this CPU has every listed feature (false off x86-64).
#[macro_export]
macro_rules! detected {
    ([$($feature:tt),*]) => {{
        #[cfg(target_arch = "x86_64")]
        let has = true $(&& ::std::arch::is_x86_feature_detected!($feature))*;
        #[cfg(not(target_arch = "x86_64"))]
        let has = false;
        has
    }};
}

#[cfg(test)]
mod tests {
    macro_rules! listed {
        ([] $($name:ident => [$($feature:tt),*];)*) => {
            vec![$((stringify!($name), vec![$($feature),*])),*]
        };
    }

    #[test]
    fn each_instruction_set_includes_the_features_of_the_slower_ones() {
        // `Auto` takes the first supported set, so a faster set must need
        // every feature of the ones after it.
        let sets: Vec<(&str, Vec<&str>)> = crate::instruction_sets!(listed);
        assert_eq!(
            sets.iter().map(|s| s.0).collect::<Vec<_>>(),
            ["Avx512", "Avx2"]
        );
        for pair in sets.windows(2) {
            for feature in &pair[1].1 {
                assert!(pair[0].1.contains(feature), "{} lacks {feature}", pair[0].0);
            }
        }
    }

    #[test]
    fn detection_agrees_with_the_standard_library() {
        #[cfg(target_arch = "x86_64")]
        assert_eq!(
            crate::detected!(["avx2", "fma"]),
            std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
        );
        assert!(crate::detected!([]) || cfg!(not(target_arch = "x86_64")));
    }
}
