// A small CSV reader for run recordings (`GET /api/v1/runs/{id}/telemetry.csv`).

/** A parsed numeric table: header names (without their units) and one column array per
 * header. */
export interface Table {
  header: string[];
  columns: number[][];
}

/** A header cell's column name, without its unit: `r1_v [m/s]` → `r1_v`. */
export function columnName(cell: string): string {
  return cell.trim().replace(/\s*\[[^\]]*\]$/, '');
}

/** Parses comma-separated numeric data with a header row; non-numbers become NaN. */
export function parseCsv(text: string): Table {
  const lines = text.split(/\r?\n/).filter((l) => l.trim() !== '');
  const header = (lines[0] ?? '').split(',').map(columnName);
  const columns: number[][] = header.map(() => []);
  for (let i = 1; i < lines.length; i++) {
    const cells = (lines[i] as string).split(',');
    header.forEach((_, j) => (columns[j] as number[]).push(Number(cells[j])));
  }
  return { header, columns };
}
