//! Deadzone uniform scalar quantiser and step search.
