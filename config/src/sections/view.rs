//! The `[view]` section of the configuration: the opt-in live view, a
//! Foxglove WebSocket server (`foxglove.websocket.v1`) that `cogmap run`
//! starts when `listen` is set:
//!
//! ```toml
//! [view]
//! listen = "127.0.0.1:8765"   # unset (the default): no server
//! ```
//!
//! The address is an IP address and a port. Nothing listens unless asked,
//! and what is asked for is taken as it is: the loopback address keeps the
//! view on this machine; another address (`0.0.0.0:8765`) is the user's
//! explicit choice to serve the network (the daemon logs a warning).

use std::net::SocketAddr;

use serde::{Deserialize, Serialize};

use crate::validate::{ensure, FieldError};

/// Where the live view listens.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ViewSection {
    /// `IP:PORT` to serve the Foxglove WebSocket protocol on; unset = off.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub listen: Option<String>,
}

impl ViewSection {
    /// The address to listen on, when the view is on and the address valid.
    pub fn address(&self) -> Option<SocketAddr> {
        self.listen.as_deref().and_then(|a| a.trim().parse().ok())
    }

    /// Checks the address; the loader reports the error at the key's position.
    pub fn validate(&self) -> Result<(), FieldError> {
        if let Some(listen) = &self.listen {
            ensure(
                listen.trim().parse::<SocketAddr>().is_ok(),
                "listen",
                format!(
                    "{listen:?} is not an IP address and port; use e.g. \"127.0.0.1:8765\" \
                     (this machine only) or leave the key out to turn the view off"
                ),
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn off_by_default_and_addresses_parse() {
        assert_eq!(ViewSection::default().address(), None);
        let on = ViewSection {
            listen: Some("127.0.0.1:8765".into()),
        };
        assert!(on.validate().is_ok());
        assert_eq!(on.address().map(|a| a.port()), Some(8765));
        let bad = ViewSection {
            listen: Some("localhost".into()),
        };
        let e = bad.validate().expect_err("no port");
        assert_eq!(e.key, "listen");
        assert!(
            e.message.contains("not an IP address and port"),
            "{}",
            e.message
        );
    }
}
