//! The HTTP/JSON decision service (contract §7).
