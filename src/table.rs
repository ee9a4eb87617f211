//! The one table renderer: every table aod prints (plain text, aligned columns) or writes into a
//! report or a study's `table.md` (a GitHub markdown pipe table), laid out by `comfy-table`.

use comfy_table::{CellAlignment, presets};

/// A header, rows of cells, and which columns are right-aligned (figures).
#[derive(Debug, Clone, Default)]
pub struct Table {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
    right: Vec<bool>,
}

impl Table {
    /// A table with this header and no rows; every column left-aligned.
    pub fn new<S: Into<String>>(header: impl IntoIterator<Item = S>) -> Self {
        let header: Vec<String> = header.into_iter().map(Into::into).collect();
        Self { right: vec![false; header.len()], header, rows: Vec::new() }
    }

    /// Right-aligns every column but the first (a label, then figures).
    pub fn figures(mut self) -> Self {
        for (i, r) in self.right.iter_mut().enumerate() {
            *r = i > 0;
        }
        self
    }

    /// Right-aligns column `i` where `right[i]` is true.
    pub fn align_right(mut self, right: &[bool]) -> Self {
        for (r, &want) in self.right.iter_mut().zip(right) {
            *r = want;
        }
        self
    }

    /// Appends a row (missing cells are empty, extra ones are dropped).
    pub fn push<S: Into<String>>(&mut self, row: impl IntoIterator<Item = S>) {
        let mut row: Vec<String> = row.into_iter().map(Into::into).collect();
        row.resize(self.header.len(), String::new());
        self.rows.push(row);
    }

    /// The table with these rows appended.
    pub fn with_rows<S: Into<String>, R: IntoIterator<Item = S>>(mut self, rows: impl IntoIterator<Item = R>) -> Self {
        for r in rows {
            self.push(r);
        }
        self
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// Whether the table has no rows.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    fn layout(
        &self,
        style: comfy_table::TableStyle,
        clean: impl Fn(&str) -> String,
        padding: (u16, u16),
    ) -> comfy_table::Table {
        let mut t = comfy_table::Table::new();
        t.load_style(style);
        t.set_header(self.header.iter().map(|h| clean(h)));
        for r in &self.rows {
            t.add_row(r.iter().map(|c| clean(c)));
        }
        for (i, column) in t.column_iter_mut().enumerate() {
            column.set_padding(padding);
            if self.right.get(i).copied().unwrap_or(false) {
                column.set_cell_alignment(CellAlignment::Right);
            }
        }
        t
    }

    /// Plain text for a terminal: the header line, then one line per row, columns two spaces
    /// apart, no trailing spaces, each line ending in a newline.
    pub fn text(&self) -> String {
        let t = self.layout(presets::NOTHING, |s| s.replace('\n', " "), (0, 2));
        let mut out = String::new();
        for line in t.lines() {
            out.push_str(line.trim_end());
            out.push('\n');
        }
        out
    }

    /// A GitHub markdown pipe table (`|` in a cell escaped, line breaks made spaces), each line
    /// ending in a newline.
    pub fn markdown(&self) -> String {
        let t = self.layout(presets::ASCII_MARKDOWN, |s| s.replace('|', "\\|").replace('\n', " "), (1, 1));
        let mut out = String::new();
        for line in t.lines() {
            out.push_str(&line);
            out.push('\n');
        }
        out
    }
}

/// `s` with every run of spaces made one: a padded table as its cells read, for tests that look
/// for a row.
#[cfg(test)]
pub(crate) fn squeezed(s: &str) -> String {
    s.split(' ').filter(|w| !w.is_empty()).collect::<Vec<_>>().join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Table {
        Table::new(["policy", "mAP"]).figures().with_rows([vec!["dqn", "0.5"], vec!["original", "0.25"]])
    }

    #[test]
    fn text_aligns_columns_and_figures_to_the_right() {
        assert_eq!(sample().text(), "policy     mAP\ndqn        0.5\noriginal  0.25\n");
        let t = sample().text();
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines.len(), 3);
        assert!(lines.iter().all(|l| l.len() == lines[2].len() && !l.ends_with(' ')), "{t}");
        assert!(lines[1].starts_with("dqn ") && lines[1].ends_with(" 0.5"), "{t}");
    }

    #[test]
    fn markdown_is_a_pipe_table_with_escaped_cells() {
        let mut t = Table::new(["a|b", "c"]);
        t.push(["x\ny"]);
        let md = t.markdown();
        let lines: Vec<&str> = md.lines().collect();
        assert_eq!(lines.len(), 3, "{md}");
        assert!(lines[0].starts_with("| a\\|b") && lines[0].ends_with('|'), "{md}");
        assert!(lines[1].chars().all(|c| c == '|' || c == '-'), "the separator: {md}");
        assert!(lines[2].starts_with("| x y") && lines[2].matches('|').count() == 3, "a missing cell is empty: {md}");
        assert!(squeezed(&sample().markdown()).contains("| original | 0.25 |\n"), "{}", sample().markdown());
    }
}
