// Input limits from the server's OpenAPI document (`GET /api/v1/openapi.json`): a form field
// takes its minimum and maximum from the schema property the server checks, so the form
// flags an out-of-range value before it is submitted, with the server's own bounds.

/** The numeric bounds of a schema property (absent where the spec states none). */
export interface Bounds {
  min?: number;
  max?: number;
  integer: boolean;
}

type Node = Record<string, unknown>;

const isNode = (v: unknown): v is Node => typeof v === 'object' && v !== null && !Array.isArray(v);

/** Follows `$ref`s (`#/components/schemas/X`) inside `doc`. */
function resolve(doc: Node, node: unknown, depth = 0): Node | null {
  if (!isNode(node) || depth > 16) return null;
  const ref = node.$ref;
  if (typeof ref !== 'string') return node;
  let target: unknown = doc;
  for (const part of ref.replace(/^#\//, '').split('/')) target = isNode(target) ? target[part] : undefined;
  return resolve(doc, target, depth + 1);
}

function numericBounds(doc: Node, raw: unknown, depth = 0): Bounds | null {
  const node = resolve(doc, raw);
  if (!node || depth > 8) return null;
  const types = Array.isArray(node.type) ? node.type : [node.type];
  if (types.includes('number') || types.includes('integer')) {
    const num = (k: string): number | undefined => (typeof node[k] === 'number' ? (node[k] as number) : undefined);
    return { min: num('minimum') ?? num('exclusiveMinimum'), max: num('maximum') ?? num('exclusiveMaximum'), integer: types.includes('integer') && !types.includes('number') };
  }
  for (const key of ['oneOf', 'anyOf', 'allOf']) {
    const variants = node[key];
    if (!Array.isArray(variants)) continue;
    for (const v of variants) {
      const b = numericBounds(doc, v, depth + 1);
      if (b) return b;
    }
  }
  return null;
}

/** The bounds of property `property` of component schema `schema` (a number, or the number
 * variant of a `oneOf`), or null when the document does not describe it as a number. */
export function schemaBounds(doc: unknown, schema: string, property: string): Bounds | null {
  if (!isNode(doc)) return null;
  const s = resolve(doc, { $ref: `#/components/schemas/${schema}` });
  const props = s?.properties;
  return isNode(props) ? numericBounds(doc, props[property]) : null;
}

/** Why `value` is outside `b` ("must be between 0.15 and 2 m"), or null when it fits. */
export function outOfBounds(value: string, b: Bounds, unit = ''): string | null {
  const u = unit ? ` ${unit}` : '';
  const range = b.min !== undefined && b.max !== undefined ? `between ${b.min} and ${b.max}${u}` : b.min !== undefined ? `at least ${b.min}${u}` : b.max !== undefined ? `at most ${b.max}${u}` : '';
  const v = Number(value);
  if (value.trim() === '' || !Number.isFinite(v)) return `must be a number${range ? ` ${range}` : ''}`;
  if (b.integer && !Number.isInteger(v)) return `must be a whole number${range ? ` ${range}` : ''}`;
  if ((b.min !== undefined && v < b.min) || (b.max !== undefined && v > b.max)) return `must be ${range}`;
  return null;
}
