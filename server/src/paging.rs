//! Pages of a listing in id order: the `limit` and `cursor` of `GET /tasks` and `GET /runs`.
//! The cursor of the next page is the last id of this one; a page holds the items after it.

/// Most items one page may hold (`?limit=`).
pub const MAX_PAGE: usize = 1000;

/// One page of a listing in id order.
#[derive(Debug, Clone, PartialEq)]
pub struct Page<T> {
    /// The items of this page.
    pub items: Vec<T>,
    /// The cursor of the next page (the last id of this one) when more items follow.
    pub next: Option<u64>,
}

/// The items of `items` (in increasing `id` order) after id `after`, at most `limit` of
/// them (all with `None`), and the cursor of the next page. No cursor leads to an empty page.
pub fn page<T>(
    items: impl IntoIterator<Item = T>,
    id: impl Fn(&T) -> u64,
    after: Option<u64>,
    limit: Option<usize>,
) -> Page<T> {
    let mut rest = items
        .into_iter()
        .filter(|item| after.is_none_or(|a| id(item) > a));
    let items: Vec<T> = rest.by_ref().take(limit.unwrap_or(usize::MAX)).collect();
    let next = match (items.last(), rest.next()) {
        (Some(last), Some(_)) => Some(id(last)),
        _ => None,
    };
    Page { items, next }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pages_follow_each_other_to_the_last_without_an_empty_one() {
        let ids: Vec<u64> = vec![2, 3, 5, 8, 9, 11, 12];
        let mut seen = Vec::new();
        let mut after = None;
        let mut pages = 0;
        loop {
            let p = page(ids.iter().copied(), |&i| i, after, Some(3));
            pages += 1;
            seen.extend(p.items);
            match p.next {
                Some(n) => after = Some(n),
                None => break,
            }
        }
        assert_eq!((seen, pages), (ids.clone(), 3));
        // Exactly a page's worth left: no cursor to an empty page.
        let p = page(ids.iter().copied(), |&i| i, Some(8), Some(3));
        assert_eq!((p.items, p.next), (vec![9, 11, 12], None));
        // A cursor past the end, or no limit.
        assert_eq!(
            page(ids.iter().copied(), |&i| i, Some(12), Some(3)).items,
            Vec::<u64>::new()
        );
        let all = page(ids.iter().copied(), |&i| i, None, None);
        assert_eq!((all.items, all.next), (ids, None));
    }
}
