//! Behaviour of navfi-core across its parts: one test binary (links once), one module a topic.

mod core {
    pub mod formats;
    pub mod golden;
    pub mod injection;
    pub mod protection;
}
