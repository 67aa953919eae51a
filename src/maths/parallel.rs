//! Work spread over the machine's cores: evaluating policies, building them.

/// `f` applied to every item, on up to the machine's parallelism in threads,
/// results in item order.
pub(crate) fn parallel_map<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let workers = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
        .min(items.len());
    if workers <= 1 {
        return items.iter().map(&f).collect();
    }
    let f = &f;
    let mut slots: Vec<Option<R>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..workers)
            .map(|t| {
                scope.spawn(move || {
                    items
                        .iter()
                        .enumerate()
                        .skip(t)
                        .step_by(workers)
                        .map(|(i, item)| (i, f(item)))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        let mut slots: Vec<Option<R>> = items.iter().map(|_| None).collect();
        for h in handles {
            if let Ok(done) = h.join() {
                for (i, r) in done {
                    slots[i] = Some(r);
                }
            }
        }
        slots
    });
    // Items whose thread failed are computed here.
    slots
        .iter_mut()
        .zip(items)
        .map(|(slot, item)| slot.take().unwrap_or_else(|| f(item)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Results come back in item order, for any number of items.
    #[test]
    fn parallel_map_keeps_order() {
        let items: Vec<usize> = (0..37).collect();
        assert_eq!(
            parallel_map(&items, |&i| i * i),
            items.iter().map(|i| i * i).collect::<Vec<_>>()
        );
        let none: Vec<usize> = Vec::new();
        assert!(parallel_map(&none, |&i| i).is_empty());
    }
}
