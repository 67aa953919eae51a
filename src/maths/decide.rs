//! Values of a library's policies at one state and the decision (contract §2, §7).
