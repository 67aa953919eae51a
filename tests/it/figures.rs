//! `fechner figures OUTDIR` through the real binary: every file is
//! well-formed SVG, and the committed `docs/figures/` equal a fresh run.

use std::collections::BTreeSet;
use std::path::Path;
use std::process::Command;

const FIGURES: [&str; 7] = [
    "fig1.svg",
    "fig2.svg",
    "fig3.svg",
    "fig4.svg",
    "fig5.svg",
    "fig6.svg",
    "figS1.svg",
];

/// A small XML well-formedness check: one root element, every tag closed in
/// order, attributes quoted, no stray `<` or `&` in text, entities known.
fn check_well_formed(text: &str) -> Result<(), String> {
    let mut stack: Vec<String> = Vec::new();
    let mut roots = 0;
    let mut rest = text;
    if let Some(after) = rest.strip_prefix("<?xml") {
        let end = after.find("?>").ok_or("unterminated XML declaration")?;
        rest = &after[end + 2..];
    }
    loop {
        let Some(open) = rest.find('<') else {
            check_text(rest)?;
            break;
        };
        check_text(&rest[..open])?;
        if stack.is_empty() && !rest[..open].trim().is_empty() {
            return Err("text outside the root element".into());
        }
        rest = &rest[open..];
        if let Some(after) = rest.strip_prefix("<!--") {
            let end = after.find("-->").ok_or("unterminated comment")?;
            rest = &after[end + 3..];
            continue;
        }
        let end = tag_end(rest).ok_or("unterminated tag")?;
        let tag = &rest[1..end];
        rest = &rest[end + 1..];
        if let Some(name) = tag.strip_prefix('/') {
            let name = name.trim();
            match stack.pop() {
                Some(open) if open == name => {}
                other => return Err(format!("</{name}> closes {other:?}")),
            }
            continue;
        }
        let self_closing = tag.ends_with('/');
        let body = tag.trim_end_matches('/');
        let name: String = body.chars().take_while(|c| !c.is_whitespace()).collect();
        if name.is_empty()
            || !name
                .chars()
                .all(|c| c.is_alphanumeric() || ":-_.".contains(c))
        {
            return Err(format!("bad tag name in <{tag}>"));
        }
        check_attributes(&body[name.len()..])?;
        if stack.is_empty() {
            roots += 1;
        }
        if !self_closing {
            stack.push(name);
        }
    }
    if !stack.is_empty() {
        return Err(format!("unclosed elements {stack:?}"));
    }
    if roots != 1 {
        return Err(format!("{roots} root elements"));
    }
    Ok(())
}

/// Index of the `>` that ends the tag starting at `s[0] == '<'`, skipping
/// quoted attribute values.
fn tag_end(s: &str) -> Option<usize> {
    let mut quote = None;
    for (i, c) in s.char_indices().skip(1) {
        match (quote, c) {
            (None, '"' | '\'') => quote = Some(c),
            (Some(q), c) if c == q => quote = None,
            (None, '>') => return Some(i),
            (None, '<') => return None,
            _ => {}
        }
    }
    None
}

fn check_attributes(mut s: &str) -> Result<(), String> {
    let mut seen = BTreeSet::new();
    loop {
        s = s.trim_start();
        if s.is_empty() {
            return Ok(());
        }
        let eq = s
            .find('=')
            .ok_or_else(|| format!("attribute without value: {s}"))?;
        let name = s[..eq].trim();
        if name.is_empty() || name.contains(char::is_whitespace) || !seen.insert(name.to_string()) {
            return Err(format!("bad or repeated attribute name {name:?}"));
        }
        let after = s[eq + 1..].trim_start();
        let q = after.chars().next().ok_or("attribute value missing")?;
        if q != '"' && q != '\'' {
            return Err(format!("unquoted value of {name}"));
        }
        let close = after[1..].find(q).ok_or("unterminated attribute value")?;
        let value = &after[1..1 + close];
        if value.contains('<') {
            return Err(format!("'<' in the value of {name}"));
        }
        check_text(value)?;
        s = &after[close + 2..];
    }
}

fn check_text(s: &str) -> Result<(), String> {
    let mut rest = s;
    while let Some(amp) = rest.find('&') {
        let after = &rest[amp + 1..];
        let semi = after.find(';').ok_or("bare '&'")?;
        let entity = &after[..semi];
        let known = ["amp", "lt", "gt", "quot", "apos"].contains(&entity)
            || (entity.starts_with('#') && entity.len() > 1);
        if !known {
            return Err(format!("unknown entity &{entity};"));
        }
        rest = &after[semi + 1..];
    }
    Ok(())
}

#[test]
fn the_checker_refuses_broken_xml() {
    assert!(check_well_formed("<svg><g></g></svg>").is_ok());
    assert!(check_well_formed("<?xml version=\"1.0\"?>\n<svg a=\"1 > 0\"/>").is_ok());
    assert!(check_well_formed("<svg><g></svg>").is_err());
    assert!(check_well_formed("<svg></svg><svg></svg>").is_err());
    assert!(check_well_formed("<svg a=1></svg>").is_err());
    assert!(check_well_formed("<svg>a & b</svg>").is_err());
    assert!(check_well_formed("<svg a=\"1\" a=\"2\"></svg>").is_err());
    assert!(check_well_formed("<svg><text>x</text>").is_err());
}

#[test]
fn figures_are_well_formed_svg_and_match_the_committed_ones() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("figures");
    let o = Command::new(env!("CARGO_BIN_EXE_fechner"))
        .arg("figures")
        .arg(&out)
        .output()
        .expect("the binary runs");
    assert!(
        o.status.success(),
        "figures failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let written: BTreeSet<String> = std::fs::read_dir(&out)
        .expect("output dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    let expected: BTreeSet<String> = FIGURES.iter().map(|s| s.to_string()).collect();
    assert_eq!(written, expected);
    let committed = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/figures");
    for name in FIGURES {
        let fresh = std::fs::read_to_string(out.join(name)).expect("read fresh figure");
        assert!(
            fresh.contains("<svg xmlns=\"http://www.w3.org/2000/svg\""),
            "{name}: no svg root"
        );
        if let Err(e) = check_well_formed(&fresh) {
            panic!("{name}: not well-formed: {e}");
        }
        let old = std::fs::read_to_string(committed.join(name))
            .unwrap_or_else(|e| panic!("docs/figures/{name}: {e}"));
        assert!(
            old == fresh,
            "docs/figures/{name} differs from a fresh run: regenerate with \
             `cargo run -- figures docs/figures`"
        );
    }
}
