//! Panics of third-party decoders on corrupt input, contained. [`contained`] runs a decoder
//! and turns its panic into an error message for the caller to name the file with; the hook
//! [`install_hook`] sets keeps a contained panic's report off the terminal (the error says it
//! instead) and prints every other panic as before.

use std::cell::Cell;
use std::panic::AssertUnwindSafe;

thread_local! {
    static CONTAINING: Cell<bool> = const { Cell::new(false) };
}

/// Runs `decode`; a panic inside it becomes `Err` with the panic's message. Only for code whose
/// state is thrown away with the error (a decoder over one file), so unwinding leaves nothing
/// half-changed behind.
pub fn contained<T>(decode: impl FnOnce() -> T) -> Result<T, String> {
    let before = CONTAINING.replace(true);
    let result = std::panic::catch_unwind(AssertUnwindSafe(decode));
    CONTAINING.set(before);
    result.map_err(|panic| {
        panic
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_else(|| "a panic".into())
    })
}

/// Installs a panic hook that is silent inside [`contained`] and the previous hook elsewhere.
pub fn install_hook() {
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if !CONTAINING.get() {
            previous(info)
        }
    }));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_panic_becomes_its_message_and_the_rest_passes_through() {
        assert_eq!(contained(|| 7), Ok(7));
        let err = contained(|| -> u8 { panic!("index out of bounds: the len is 3 but the index is 3") });
        assert_eq!(err, Err("index out of bounds: the len is 3 but the index is 3".to_string()));
        assert!(!CONTAINING.get());
    }
}
