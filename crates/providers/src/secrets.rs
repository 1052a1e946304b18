//! The secrets scrubber: every API key a client reads is registered here, and every string the
//! project writes (transcripts, reports, logs, standard output) passes [`scrub_secrets`], which
//! masks the registered values whatever brought them there (an error body, a model's answer, a
//! user's request).
//!
//! ```
//! use graspgraph_providers::{register_secret, scrub_secrets};
//! register_secret("sk-doc-example-0123456789");
//! assert_eq!(scrub_secrets("key sk-doc-example-0123456789 leaked"), "key <redacted> leaked");
//! ```

use std::borrow::Cow;
use std::sync::{PoisonError, RwLock};

/// What a secret is replaced with.
pub const REDACTED: &str = "<redacted>";

/// The shortest value registered: a shorter one would mask ordinary words (API keys are tens of
/// characters long).
const MIN_SECRET_CHARS: usize = 8;

/// The registered secrets' values, process-wide: a run's layers each read their own key, and
/// every writer must mask all of them.
static SECRETS: RwLock<Vec<String>> = RwLock::new(Vec::new());

/// Registers `value` (trimmed) as a secret to mask from now on; values shorter than 8
/// characters are not registered.
pub fn register_secret(value: &str) {
    let value = value.trim();
    if value.chars().count() < MIN_SECRET_CHARS {
        return;
    }
    let mut secrets = SECRETS.write().unwrap_or_else(PoisonError::into_inner);
    if !secrets.iter().any(|s| s == value) {
        secrets.push(value.to_owned());
        // Longest first, so that a secret containing another is masked whole.
        secrets.sort_by_key(|s| std::cmp::Reverse(s.len()));
    }
}

/// `text` with every registered secret replaced by [`REDACTED`].
pub fn scrub_secrets(text: &str) -> Cow<'_, str> {
    let secrets = SECRETS.read().unwrap_or_else(PoisonError::into_inner);
    let mut out = Cow::Borrowed(text);
    for secret in secrets.iter() {
        if out.contains(secret.as_str()) {
            out = Cow::Owned(out.replace(secret.as_str(), REDACTED));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn registered_secrets_are_masked_and_short_values_ignored() {
        register_secret("  sk-unit-test-secret-value-1  ");
        register_secret("abc");
        assert_eq!(
            scrub_secrets("a sk-unit-test-secret-value-1 b abc"),
            "a <redacted> b abc"
        );
        assert!(matches!(scrub_secrets("nothing here"), Cow::Borrowed(_)));
    }
}
