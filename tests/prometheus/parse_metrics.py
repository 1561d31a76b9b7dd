"""Parses a Prometheus text exposition with the reference Python client's parser and prints
what it read as JSON.

Usage: python parse_metrics.py < METRICS

Prints [{"name", "type", "documentation", "samples": [{"name", "labels", "value"}]}, ...]
in the order of the exposition; infinite and NaN values as the strings "+Inf", "-Inf" and
"NaN". A text the parser refuses ends the script with its error.
"""
import json
import math
import sys

from prometheus_client.parser import text_string_to_metric_families


def number(v):
    if math.isnan(v):
        return "NaN"
    if math.isinf(v):
        return "+Inf" if v > 0 else "-Inf"
    return v


def main():
    families = []
    for family in text_string_to_metric_families(sys.stdin.read()):
        families.append(
            {
                "name": family.name,
                "type": family.type,
                "documentation": family.documentation,
                "samples": [
                    {"name": s.name, "labels": s.labels, "value": number(s.value)}
                    for s in family.samples
                ],
            }
        )
    print(json.dumps(families))


if __name__ == "__main__":
    main()
