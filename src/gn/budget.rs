//! What a parse may hold and produce: the bytes held by `set` variables at once and the
//! bytes of all words after substitution. Both are counted as the parse goes, so a script
//! that copies one long value into many variables, or substitutes it into many words, is
//! refused at the command that passes the bound, with an error naming the limit.

use std::collections::HashMap;

use super::diag::{Diagnostic, Span};

/// Bounds on a parse, in bytes (set from `scene::Limits`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ParseLimits {
    /// The longest word after substitution (`max_script_bytes`).
    pub max_word_bytes: usize,
    /// Names and values of all `set` variables held at once (`max_variable_bytes`).
    pub max_variable_bytes: usize,
    /// All words after substitution, summed over the whole script (`max_expanded_bytes`).
    pub max_expanded_bytes: usize,
}

/// Bytes a variable holds besides its name and value: its entry in the table of
/// variables (two strings, 48 bytes, in a table kept at most 7/8 full) and the two
/// allocations' bookkeeping.
pub const VARIABLE_OVERHEAD: usize = 64;

/// The variables defined so far, and the bytes they hold: names, values and
/// `VARIABLE_OVERHEAD` each.
pub struct Variables {
    values: HashMap<String, String>,
    bytes: usize,
    max: usize,
}

impl Variables {
    pub fn new(max: usize) -> Variables {
        Variables { values: HashMap::new(), bytes: 0, max }
    }

    pub fn values(&self) -> &HashMap<String, String> {
        &self.values
    }

    /// Defines `name` (a redefinition replaces the old value, whose bytes are freed), or
    /// refuses at `at` if the variables would then hold more than the limit.
    pub fn set(&mut self, name: String, value: String, at: Span) -> Result<(), Diagnostic> {
        let held = |name: &str, value: &str| VARIABLE_OVERHEAD + name.len() + value.len();
        let old = self.values.get(&name).map_or(0, |v| held(&name, v));
        let bytes = (self.bytes - old).saturating_add(held(&name, &value));
        if bytes > self.max {
            let d = Diagnostic::new(
                at,
                format!("the variables would hold {bytes} bytes, over the limit of {} bytes", self.max),
            )
            .with_help("each variable holds a copy of its value: define fewer or shorter ones")
            .with_limit("max_variable_bytes", self.max as u64);
            return Err(d);
        }
        self.bytes = bytes;
        self.values.insert(name, value);
        Ok(())
    }
}

/// The bytes of words after substitution, summed over the commands read so far.
pub struct Expanded {
    bytes: usize,
    max: usize,
}

impl Expanded {
    pub fn new(max: usize) -> Expanded {
        Expanded { bytes: 0, max }
    }

    /// Counts a word of `len` bytes, or refuses at `at` if the total passes the limit.
    pub fn add(&mut self, len: usize, at: Span) -> Result<(), Diagnostic> {
        self.bytes = self.bytes.saturating_add(len);
        if self.bytes > self.max {
            let d = Diagnostic::new(at, format!("the words after substitution pass the limit of {} bytes", self.max))
                .with_help("each `$NAME` is a copy of the variable's value: substitute long values less often")
                .with_limit("max_expanded_bytes", self.max as u64);
            return Err(d);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn redefinition_replaces_so_the_live_total_counts() {
        let max = 2 * VARIABLE_OVERHEAD + 10;
        let mut vars = Variables::new(max);
        for _ in 0..100 {
            vars.set("a".into(), "xxxxxxxx".into(), Span::default()).unwrap();
        }
        let e = vars.set("b".into(), "xx".into(), Span::default()).unwrap_err();
        assert_eq!(e.limit.map(|l| l.name), Some("max_variable_bytes"));
        let message = format!("{} bytes, over the limit of {max} bytes", 2 * VARIABLE_OVERHEAD + 12);
        assert!(e.message.contains(&message), "{}", e.message);
        vars.set("a".into(), "x".into(), Span::default()).unwrap();
        vars.set("b".into(), "xxxxxx".into(), Span::default()).unwrap();
    }

    #[test]
    fn expanded_bytes_are_summed_over_the_script() {
        let mut expanded = Expanded::new(100);
        for _ in 0..10 {
            expanded.add(10, Span::default()).unwrap();
        }
        let e = expanded.add(1, Span::new(5, 8)).unwrap_err();
        assert_eq!(e.span, Span::new(5, 8));
        assert_eq!(e.limit.map(|l| (l.name, l.value)), Some(("max_expanded_bytes", 100)));
    }
}
